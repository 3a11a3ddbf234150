import twinbody, twinbody.cli; print(twinbody.__file__)
